//! A buffer of a fixed capacity, made once: a cycle's inputs and outputs
//! fill it without allocating.

/// Up to `capacity` items, oldest first.
#[derive(Debug, Clone)]
pub struct Bounded<T> {
    items: Vec<T>,
}

impl<T> Bounded<T> {
    pub fn new(capacity: usize) -> Self {
        Self {
            items: Vec::with_capacity(capacity.max(1)),
        }
    }

    pub fn capacity(&self) -> usize {
        self.items.capacity()
    }

    /// Appends `item`, dropping the oldest when full: for samples, of
    /// which the newest matter.
    pub fn push_newest(&mut self, item: T) {
        if self.items.len() == self.items.capacity() {
            self.items.remove(0);
        }
        self.items.push(item);
    }

    /// Appends `item` when there is room; gives it back when full: for
    /// requests, which must each be answered or refused.
    pub fn try_push(&mut self, item: T) -> Result<(), T> {
        if self.items.len() == self.items.capacity() {
            return Err(item);
        }
        self.items.push(item);
        Ok(())
    }

    pub fn clear(&mut self) {
        self.items.clear();
    }
}

impl<T> std::ops::Deref for Bounded<T> {
    type Target = [T];

    fn deref(&self) -> &[T] {
        &self.items
    }
}

impl<'a, T> IntoIterator for &'a Bounded<T> {
    type Item = &'a T;
    type IntoIter = std::slice::Iter<'a, T>;

    fn into_iter(self) -> Self::IntoIter {
        self.items.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_buffer_keeps_the_newest_samples_and_refuses_requests() {
        let mut b = Bounded::new(3);
        for k in 0..5 {
            b.push_newest(k);
        }
        assert_eq!(&*b, &[2, 3, 4]);
        assert_eq!(b.try_push(9), Err(9));
        b.clear();
        assert_eq!(b.try_push(9), Ok(()));
        assert_eq!(&*b, &[9]);
        assert_eq!(b.capacity(), 3, "clearing keeps the buffer");
    }
}
