//! JSON for numbers that may be NaN. JSON has no NaN: `serde_json` writes one as `null`, and a
//! plain `f64` cannot read `null` back. The types of a run's results (summary fields, series)
//! read their numbers with [`nan_null`], so that a result written to the sweep journal reads
//! back as it was (a NaN local exponent, a series sample before the arch exists).

use serde::{Deserialize, Deserializer};

/// A value that reads `null` numbers back as NaN (and every other value as usual).
pub trait NanNull: Sized {
    /// Reads the value.
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error>;
}

/// `#[serde(deserialize_with = "crate::json::nan_null")]`: [`NanNull::read`].
pub fn nan_null<'de, D: Deserializer<'de>, T: NanNull>(d: D) -> Result<T, D::Error> {
    T::read(d)
}

fn nan(v: Option<f64>) -> f64 {
    v.unwrap_or(f64::NAN)
}

impl NanNull for f64 {
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Option::<f64>::deserialize(d).map(nan)
    }
}

impl NanNull for Vec<f64> {
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Vec::<Option<f64>>::deserialize(d)?
            .into_iter()
            .map(nan)
            .collect())
    }
}

impl NanNull for Vec<Vec<f64>> {
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Vec::<Vec<Option<f64>>>::deserialize(d)?
            .into_iter()
            .map(|v| v.into_iter().map(nan).collect())
            .collect())
    }
}

impl NanNull for Vec<[f64; 2]> {
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Vec::<[Option<f64>; 2]>::deserialize(d)?
            .into_iter()
            .map(|[a, b]| [nan(a), nan(b)])
            .collect())
    }
}

impl NanNull for Option<[f64; 2]> {
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Option::<[Option<f64>; 2]>::deserialize(d)?.map(|[a, b]| [nan(a), nan(b)]))
    }
}

impl<K: for<'a> Deserialize<'a>> NanNull for Vec<(K, Vec<f64>)> {
    fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Ok(Vec::<(K, Vec<Option<f64>>)>::deserialize(d)?
            .into_iter()
            .map(|(k, v)| (k, v.into_iter().map(nan).collect()))
            .collect())
    }
}

/// Types whose JSON has no number that could be NaN read as usual.
macro_rules! as_usual {
    ($($t:ty),*) => {$(
        impl NanNull for $t {
            fn read<'de, D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                <$t>::deserialize(d)
            }
        }
    )*};
}
as_usual!(u32, u64, usize, String, Option<f64>);

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Serialize, Deserialize)]
    struct Probe {
        #[serde(deserialize_with = "nan_null")]
        x: f64,
        #[serde(deserialize_with = "nan_null")]
        pairs: Vec<[f64; 2]>,
        #[serde(deserialize_with = "nan_null")]
        named: Vec<(String, Vec<f64>)>,
        maybe: Option<f64>,
    }

    #[test]
    fn nan_reads_back_as_nan_and_none_as_none() {
        let p = Probe {
            x: f64::NAN,
            pairs: vec![[0.5, f64::NAN]],
            named: vec![("a".into(), vec![1.0, f64::NAN])],
            maybe: None,
        };
        let text = serde_json::to_string(&p).unwrap();
        let q: Probe = serde_json::from_str(&text).unwrap();
        assert!(q.x.is_nan() && q.pairs[0][1].is_nan() && q.named[0].1[1].is_nan());
        assert_eq!((q.pairs[0][0], q.named[0].1[0], q.maybe), (0.5, 1.0, None));
    }
}
