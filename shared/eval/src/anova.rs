//! Two-way mixed ANOVA: one within-subjects factor (the controller) and one
//! between-subjects factor (the endoscope type), subjects nested in types.

use serde::Serialize;
use statrs::distribution::{ContinuousCDF, FisherSnedecor};

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Effect {
    pub effect: &'static str,
    pub df_effect: f64,
    pub df_error: f64,
    pub sum_sq: f64,
    pub f: f64,
    pub p: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum AnovaError {
    /// Fewer than two groups, two levels, or a group with one subject.
    TooSmall,
    /// Subjects with different numbers of within-subject levels.
    Ragged,
}

impl std::fmt::Display for AnovaError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooSmall => {
                f.write_str("anova: need two groups of at least two subjects and two levels")
            }
            Self::Ragged => f.write_str("anova: every subject needs one value per level"),
        }
    }
}

impl std::error::Error for AnovaError {}

fn p_value(f: f64, df1: f64, df2: f64) -> f64 {
    if !f.is_finite() {
        return 0.0;
    }
    FisherSnedecor::new(df1, df2).map_or(f64::NAN, |d| d.sf(f))
}

/// `groups[g][i][j]`: subject `i` of group `g` at within level `j`.
/// Returns the between factor, the within factor and their interaction.
pub fn mixed_anova(groups: &[Vec<Vec<f64>>]) -> Result<[Effect; 3], AnovaError> {
    let k = groups.first().and_then(|g| g.first()).map_or(0, Vec::len);
    if groups.len() < 2 || k < 2 || groups.iter().any(|g| g.len() < 2) {
        return Err(AnovaError::TooSmall);
    }
    if groups.iter().flatten().any(|s| s.len() != k) {
        return Err(AnovaError::Ragged);
    }
    let kf = k as f64;
    let n_total: usize = groups.iter().map(Vec::len).sum();
    let all = || groups.iter().flatten().flatten();
    let grand = all().sum::<f64>() / (n_total as f64 * kf);
    let ss_total: f64 = all().map(|y| (y - grand).powi(2)).sum();
    let subject_mean = |s: &Vec<f64>| s.iter().sum::<f64>() / kf;
    let ss_subjects: f64 = groups
        .iter()
        .flatten()
        .map(|s| kf * (subject_mean(s) - grand).powi(2))
        .sum();
    let group_mean = |g: &Vec<Vec<f64>>| g.iter().map(subject_mean).sum::<f64>() / g.len() as f64;
    let ss_group: f64 = groups
        .iter()
        .map(|g| kf * g.len() as f64 * (group_mean(g) - grand).powi(2))
        .sum();
    let level_mean = |j: usize| groups.iter().flatten().map(|s| s[j]).sum::<f64>() / n_total as f64;
    let ss_level: f64 = (0..k)
        .map(|j| n_total as f64 * (level_mean(j) - grand).powi(2))
        .sum();
    let ss_cells: f64 = groups
        .iter()
        .map(|g| {
            (0..k)
                .map(|j| {
                    let cell = g.iter().map(|s| s[j]).sum::<f64>() / g.len() as f64;
                    g.len() as f64 * (cell - grand).powi(2)
                })
                .sum::<f64>()
        })
        .sum();
    let ss_interaction = ss_cells - ss_group - ss_level;
    let ss_error_between = ss_subjects - ss_group;
    let ss_error_within = ss_total - ss_subjects - ss_level - ss_interaction;
    let n_groups = groups.len() as f64;
    let df_group = n_groups - 1.0;
    let df_error_between = n_total as f64 - n_groups;
    let df_level = kf - 1.0;
    let df_interaction = df_group * df_level;
    let df_error_within = df_error_between * df_level;
    let effect = |effect, ss: f64, df: f64, ss_err: f64, df_err: f64| {
        let f = (ss / df) / (ss_err / df_err);
        Effect {
            effect,
            df_effect: df,
            df_error: df_err,
            sum_sq: ss,
            f,
            p: p_value(f, df, df_err),
        }
    };
    Ok([
        effect(
            "endoscope",
            ss_group,
            df_group,
            ss_error_between,
            df_error_between,
        ),
        effect(
            "controller",
            ss_level,
            df_level,
            ss_error_within,
            df_error_within,
        ),
        effect(
            "interaction",
            ss_interaction,
            df_interaction,
            ss_error_within,
            df_error_within,
        ),
    ])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_hand_computed_design() {
        // Two groups of three subjects, three levels. Reference values from
        // the textbook decomposition, computed independently below.
        let groups = vec![
            vec![
                vec![1.0, 2.0, 4.0],
                vec![2.0, 3.0, 5.0],
                vec![1.5, 2.0, 5.5],
            ],
            vec![
                vec![2.0, 2.5, 3.0],
                vec![3.0, 3.0, 4.5],
                vec![2.5, 3.5, 4.0],
            ],
        ];
        let [endo, ctrl, inter] = mixed_anova(&groups).unwrap();
        // Reference values computed independently (plain Python) from the
        // textbook decomposition of this design.
        assert!(
            (ctrl.sum_sq - 17.333_333_333).abs() < 1e-6,
            "{}",
            ctrl.sum_sq
        );
        assert!((endo.sum_sq - 0.222_222_222).abs() < 1e-6);
        assert!((inter.sum_sq - 3.444_444_444).abs() < 1e-6);
        assert!((ctrl.f - 56.727_272_727).abs() < 1e-6, "{}", ctrl.f);
        assert!((endo.f - 0.271_186_440).abs() < 1e-6, "{}", endo.f);
        assert!((inter.f - 11.272_727_273).abs() < 1e-6, "{}", inter.f);
        assert_eq!((ctrl.df_effect, ctrl.df_error), (2.0, 8.0));
        assert_eq!((endo.df_effect, endo.df_error), (1.0, 4.0));
        assert_eq!((inter.df_effect, inter.df_error), (2.0, 8.0));
        assert!(ctrl.p < 0.001, "strong level effect: p {}", ctrl.p);
        assert!(endo.p > 0.05, "no group effect: p {}", endo.p);
        // p of F(2, 8) = 56.73 is about 1.9e-5.
        assert!((ctrl.p - 1.9e-5).abs() < 0.3e-5, "{}", ctrl.p);
    }

    #[test]
    fn rejects_degenerate_designs() {
        assert_eq!(
            mixed_anova(&[vec![vec![1.0, 2.0]]]),
            Err(AnovaError::TooSmall)
        );
        let ragged = vec![
            vec![vec![1.0, 2.0], vec![1.0]],
            vec![vec![1.0, 2.0], vec![1.0, 2.0]],
        ];
        assert_eq!(mixed_anova(&ragged), Err(AnovaError::Ragged));
    }
}
