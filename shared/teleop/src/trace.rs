//! An operator trace (`time_s,x,y,deadman,clutch`): what a simulated
//! master device replays, as the `js_event`s a real one would send, so the
//! trace runs through the same reader as a device.

use crate::{JsEvent, JsKind, Mapping};

/// One row: the stick's deflection in [-1, 1] per DOF and the buttons.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    pub time_s: f64,
    pub deflection: [f64; 2],
    pub deadman: bool,
    pub clutch: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct OperatorTrace {
    pub rows: Vec<TraceRow>,
}

/// What is wrong with a trace, by line and column.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TraceError {
    #[error("operator trace: the header is {0:?}, expected \"time_s,x,y,deadman,clutch\"")]
    Header(String),
    #[error("operator trace: line {line}: {column} is {value:?}, expected {expected}")]
    Field {
        line: usize,
        column: &'static str,
        value: String,
        expected: &'static str,
    },
    #[error("operator trace: no rows")]
    Empty,
}

const COLUMNS: [&str; 5] = ["time_s", "x", "y", "deadman", "clutch"];

/// The trace that ships, `data/teleop/operator-trace.csv`: about 60 s of
/// reaching moves with pauses, clutching and deadman releases.
pub const SHIPPED_CSV: &str = include_str!("../../../data/teleop/operator-trace.csv");

impl OperatorTrace {
    pub fn parse(text: &str) -> Result<Self, TraceError> {
        let mut lines = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty());
        let header = lines.next().map(|(_, l)| l.trim()).unwrap_or_default();
        if header.split(',').map(str::trim).ne(COLUMNS) {
            return Err(TraceError::Header(header.to_string()));
        }
        let mut rows: Vec<TraceRow> = vec![];
        for (i, l) in lines {
            let line = i + 1;
            let cells: Vec<&str> = l.split(',').map(str::trim).collect();
            let field = |c: usize, expected: &'static str| TraceError::Field {
                line,
                column: COLUMNS.get(c).copied().unwrap_or("a sixth column"),
                value: cells.get(c).copied().unwrap_or("").to_string(),
                expected,
            };
            if cells.len() != COLUMNS.len() {
                return Err(field(cells.len().min(5), "five columns"));
            }
            let number = |c: usize, expected, ok: &dyn Fn(f64) -> bool| {
                cells[c]
                    .parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite() && ok(*v))
                    .ok_or_else(|| field(c, expected))
            };
            let after = rows.last().map_or(f64::NEG_INFINITY, |r| r.time_s);
            let time_s = number(0, "a time after the row before's", &|t| {
                t > after && t >= 0.0
            })?;
            let unit = |v: f64| (-1.0..=1.0).contains(&v);
            let x = number(1, "a deflection in [-1, 1]", &unit)?;
            let y = number(2, "a deflection in [-1, 1]", &unit)?;
            let button = |c: usize| match cells[c] {
                "0" => Ok(false),
                "1" => Ok(true),
                _ => Err(field(c, "0 or 1")),
            };
            rows.push(TraceRow {
                time_s,
                deflection: [x, y],
                deadman: button(3)?,
                clutch: button(4)?,
            });
        }
        if rows.is_empty() {
            return Err(TraceError::Empty);
        }
        Ok(Self { rows })
    }

    /// The events a device mapped by `mapping` sends for this trace, each
    /// at its time (s from the trace's start): the initial state of the
    /// mapped axes and buttons as on open, then every row's axes (a real
    /// stick's noise keeps them coming while it is held off centre) and
    /// each button that changed.
    pub fn events(&self, mapping: &Mapping) -> Vec<(f64, JsEvent)> {
        let raw = |d: f64, invert: bool| {
            let v = (d * 32767.0).round() as i16;
            if invert {
                -v
            } else {
                v
            }
        };
        let event = |t: f64, kind, number, value, init| {
            let time_ms = (t * 1e3).round() as u32;
            (
                t,
                JsEvent {
                    time_ms,
                    value,
                    kind,
                    init,
                    number,
                },
            )
        };
        let mut out = vec![];
        let mut last: Option<TraceRow> = None;
        for row in &self.rows {
            let init = last.is_none();
            let t = row.time_s;
            for (a, d) in [
                (&mapping.x, row.deflection[0]),
                (&mapping.y, row.deflection[1]),
            ] {
                out.push(event(t, JsKind::Axis, a.axis, raw(d, a.invert), init));
            }
            for (button, down, was) in [
                (mapping.deadman_button, row.deadman, last.map(|l| l.deadman)),
                (mapping.clutch_button, row.clutch, last.map(|l| l.clutch)),
            ] {
                if was != Some(down) {
                    out.push(event(t, JsKind::Button, button, i16::from(down), init));
                }
            }
            last = Some(*row);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Master;

    const TRACE: &str =
        "time_s,x,y,deadman,clutch\n0.0,0,0,0,0\n0.5,0.5,-0.25,1,0\n1.0,0.5,-0.25,1,1\n";

    #[test]
    fn a_trace_replays_through_the_reader_as_it_was_written() {
        let trace = OperatorTrace::parse(TRACE).unwrap();
        let mapping = Mapping::generic_gamepad();
        let mut master = Master::default();
        let mut decoder = crate::JsDecoder::default();
        let bytes: Vec<u8> = trace
            .events(&mapping)
            .iter()
            .flat_map(|(_, e)| e.to_bytes())
            .collect();
        decoder.push(&bytes, |e| master.apply(e, &mapping, 1.0));
        let expected_x = mapping
            .deflection(0, (0.5 * 32767.0f64).round() as i16)
            .unwrap()
            .1;
        let expected_y = mapping
            .deflection(1, (0.25 * 32767.0f64).round() as i16)
            .unwrap()
            .1;
        assert_eq!(master.deflection, [expected_x, expected_y]);
        assert!(
            expected_y < 0.0,
            "y is inverted on the device, not in the trace"
        );
        assert!(master.deadman && master.clutch);
        assert_eq!(decoder.skipped_bytes, 0);
    }

    #[test]
    fn a_bad_trace_names_its_line_and_column() {
        let err = |text: &str| OperatorTrace::parse(text).unwrap_err().to_string();
        let e = err("time_s,x,y,deadman,clutch\n0.0,1.5,0,0,0\n");
        assert!(e.contains("line 2") && e.contains("x is \"1.5\""), "{e}");
        let e = err("time_s,x,y,deadman,clutch\n0.0,0,0,0,0\n0.0,0,0,1,0\n");
        assert!(e.contains("line 3") && e.contains("time_s"), "{e}");
        let e = err("time_s,x,y,deadman,clutch\n0.0,0,0,2,0\n");
        assert!(e.contains("deadman") && e.contains("0 or 1"), "{e}");
        let e = err("time,x,y\n");
        assert!(e.contains("header"), "{e}");
        let e = err("time_s,x,y,deadman,clutch\n0.0,0,0\n");
        assert!(e.contains("five columns"), "{e}");
    }
}
