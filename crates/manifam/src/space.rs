//! The parameter space Ω: a box in ℝᵈ (§3.1 of the paper).

use crate::error::{Error, Result};
use crate::rng::Rng;
use rand::Rng as _;
use serde::{Deserialize, Serialize};

/// One Latin hypercube of `n` points in [0, 1)ᵈ: in every dimension each of the n strata
/// [i/n, (i+1)/n) holds one point, placed uniformly within it.
pub fn latin_hypercube(n: usize, d: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
    let mut out = vec![vec![0.0; d]; n];
    let mut perm: Vec<usize> = (0..n).collect();
    for j in 0..d {
        for i in (1..n).rev() {
            let r = rng.random_range(0..=i);
            perm.swap(i, r);
        }
        for i in 0..n {
            out[i][j] = (perm[i] as f64 + rng.random::<f64>()) / n as f64;
        }
    }
    out
}

/// The box Ω = [lower₁, upper₁] × … × [lower_d, upper_d] from which θ is drawn.
///
/// Deserialising goes through [`ParamSpace::new`], so a stored Ω is checked like a new one:
///
/// ```
/// use manifam::ParamSpace;
/// let bad = r#"{"lower": [1.0], "upper": [0.0], "names": ["x"]}"#;
/// let e = serde_json::from_str::<ParamSpace>(bad).unwrap_err();
/// assert!(e.to_string().contains("lower bound 1 must be below upper bound 0"), "{e}");
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "StoredSpace")]
pub struct ParamSpace {
    lower: Vec<f64>,
    upper: Vec<f64>,
    names: Vec<String>,
}

/// The serialised form of [`ParamSpace`], checked by [`ParamSpace::new`] on the way in.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredSpace {
    lower: Vec<f64>,
    upper: Vec<f64>,
    names: Vec<String>,
}

impl TryFrom<StoredSpace> for ParamSpace {
    type Error = Error;
    fn try_from(s: StoredSpace) -> Result<Self> {
        ParamSpace::new(s.lower, s.upper, Some(s.names))
    }
}

impl ParamSpace {
    /// A validated space. `names` may be `None` (then `theta0 … theta{d-1}`).
    ///
    /// Rejects d = 0, bounds of different lengths, non-finite bounds, lower ≥ upper, a wrong
    /// number of names and repeated names.
    pub fn new(lower: Vec<f64>, upper: Vec<f64>, names: Option<Vec<String>>) -> Result<Self> {
        if lower.is_empty() {
            return Err(Error::invalid(
                "space",
                "dimension d is 0: give at least one lower and upper bound",
            ));
        }
        if lower.len() != upper.len() {
            return Err(Error::invalid(
                "space",
                format!(
                    "{} lower bounds but {} upper bounds: give one of each per dimension",
                    lower.len(),
                    upper.len()
                ),
            ));
        }
        for (i, (&lo, &hi)) in lower.iter().zip(&upper).enumerate() {
            if !lo.is_finite() || !hi.is_finite() {
                return Err(Error::invalid(
                    "space",
                    format!("dimension {i}: bounds [{lo}, {hi}] must be finite numbers"),
                ));
            }
            if lo >= hi {
                return Err(Error::invalid(
                    "space",
                    format!("dimension {i}: lower bound {lo} must be below upper bound {hi}"),
                ));
            }
        }
        let d = lower.len();
        let names = match names {
            None => (0..d).map(|i| format!("theta{i}")).collect(),
            Some(names) => {
                if names.len() != d {
                    return Err(Error::invalid(
                        "space",
                        format!(
                            "{} names for {d} dimensions: give one name per dimension",
                            names.len()
                        ),
                    ));
                }
                for (i, n) in names.iter().enumerate() {
                    if n.is_empty() {
                        return Err(Error::invalid(
                            "space",
                            format!("name of dimension {i} is empty"),
                        ));
                    }
                    if names[..i].contains(n) {
                        return Err(Error::invalid(
                            "space",
                            format!("name {n:?} is used twice: names must be unique"),
                        ));
                    }
                }
                names
            }
        };
        Ok(ParamSpace {
            lower,
            upper,
            names,
        })
    }

    /// The unit cube [0, 1]ᵈ.
    pub fn unit(d: usize) -> Result<Self> {
        ParamSpace::new(vec![0.0; d], vec![1.0; d], None)
    }

    /// Dimension d of Ω.
    pub fn dim(&self) -> usize {
        self.lower.len()
    }
    /// Lower bounds.
    pub fn lower(&self) -> &[f64] {
        &self.lower
    }
    /// Upper bounds.
    pub fn upper(&self) -> &[f64] {
        &self.upper
    }
    /// Parameter names, one per dimension.
    pub fn names(&self) -> &[String] {
        &self.names
    }
    /// Whether θ lies inside Ω (bounds included).
    pub fn contains(&self, theta: &[f64]) -> bool {
        assert_eq!(theta.len(), self.dim(), "theta has the wrong dimension");
        theta
            .iter()
            .zip(&self.lower)
            .zip(&self.upper)
            .all(|((&x, &lo), &hi)| x >= lo && x <= hi)
    }
    /// Maps a point of the unit cube to Ω.
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        assert_eq!(u.len(), self.dim(), "point has the wrong dimension");
        u.iter()
            .zip(&self.lower)
            .zip(&self.upper)
            .map(|((&u, &lo), &hi)| lo + u * (hi - lo))
            .collect()
    }
    /// Maps θ in Ω to the unit cube: uⱼ = (θⱼ − lowerⱼ) / (upperⱼ − lowerⱼ).
    pub fn to_unit(&self, theta: &[f64]) -> Vec<f64> {
        assert_eq!(theta.len(), self.dim(), "theta has the wrong dimension");
        theta
            .iter()
            .zip(&self.lower)
            .zip(&self.upper)
            .map(|((&x, &lo), &hi)| (x - lo) / (hi - lo))
            .collect()
    }
    /// The widths upperⱼ − lowerⱼ.
    pub fn widths(&self) -> Vec<f64> {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(lo, hi)| hi - lo)
            .collect()
    }
    /// One Latin hypercube of `n` points in Ω ([`latin_hypercube`] mapped by
    /// [`ParamSpace::from_unit`]).
    pub fn latin_hypercube(&self, n: usize, rng: &mut Rng) -> Vec<Vec<f64>> {
        latin_hypercube(n, self.dim(), rng)
            .iter()
            .map(|u| self.from_unit(u))
            .collect()
    }
    /// Volume of Ω.
    pub fn volume(&self) -> f64 {
        self.lower
            .iter()
            .zip(&self.upper)
            .map(|(lo, hi)| hi - lo)
            .product()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_empty() {
        assert!(ParamSpace::new(vec![], vec![], None).is_err());
    }
    #[test]
    fn rejects_length_mismatch() {
        assert!(ParamSpace::new(vec![0.0], vec![1.0, 2.0], None).is_err());
    }
    #[test]
    fn rejects_non_finite() {
        assert!(ParamSpace::new(vec![f64::NAN], vec![1.0], None).is_err());
        assert!(ParamSpace::new(vec![0.0], vec![f64::INFINITY], None).is_err());
    }
    #[test]
    fn rejects_inverted_bounds() {
        let e = ParamSpace::new(vec![0.0, 2.0], vec![1.0, 2.0], None).unwrap_err();
        assert!(e.to_string().contains("dimension 1"), "{e}");
    }
    #[test]
    fn rejects_bad_names() {
        assert!(ParamSpace::new(vec![0.0; 2], vec![1.0; 2], Some(vec!["a".into()])).is_err());
        assert!(ParamSpace::new(
            vec![0.0; 2],
            vec![1.0; 2],
            Some(vec!["a".into(), "a".into()])
        )
        .is_err());
    }
    #[test]
    fn maps_unit_cube_and_tests_membership() {
        let s = ParamSpace::new(vec![-1.0, 0.0], vec![1.0, 10.0], None).unwrap();
        assert_eq!(s.from_unit(&[0.5, 0.1]), vec![0.0, 1.0]);
        assert!(s.contains(&[1.0, 10.0]));
        assert!(!s.contains(&[1.01, 5.0]));
        assert_eq!(s.names()[1], "theta1");
        assert!((s.volume() - 20.0).abs() < 1e-12);
        assert_eq!(s.to_unit(&[0.0, 1.0]), vec![0.5, 0.1]);
        assert_eq!(s.widths(), vec![2.0, 10.0]);
    }
    #[test]
    fn latin_hypercube_puts_one_point_in_each_stratum() {
        let s = ParamSpace::new(vec![0.0, -5.0, 2.0], vec![1.0, 5.0, 3.0], None).unwrap();
        let pts = s.latin_hypercube(50, &mut crate::rng::from_seed(1));
        for j in 0..3 {
            let mut cells: Vec<usize> = pts
                .iter()
                .map(|p| (s.to_unit(p)[j] * 50.0) as usize)
                .collect();
            cells.sort();
            assert_eq!(cells, (0..50).collect::<Vec<_>>());
        }
    }
    #[test]
    fn deserialising_checks_like_new() {
        let s = ParamSpace::new(vec![-1.0, 0.0], vec![1.0, 10.0], None).unwrap();
        let text = serde_json::to_string(&s).unwrap();
        assert_eq!(serde_json::from_str::<ParamSpace>(&text).unwrap(), s);
        for bad in [
            r#"{"lower": [], "upper": [], "names": []}"#,
            r#"{"lower": [0.0], "upper": [1.0, 2.0], "names": ["a"]}"#,
            r#"{"lower": [0.0, 0.0], "upper": [1.0, 1.0], "names": ["a", "a"]}"#,
            r#"{"lower": [0.0], "upper": [1.0], "names": ["a"], "extra": 1}"#,
        ] {
            assert!(serde_json::from_str::<ParamSpace>(bad).is_err(), "{bad}");
        }
    }
}
