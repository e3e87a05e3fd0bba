//! Exact lengths for fixed-size settings arrays.
//!
//! serde's `[T; N]` reads the first `N` entries of a TOML array and, with the `toml`
//! deserializer, drops the rest without a word (`state_weight = [10, 10, 10, 0, 10, 0, 5]`
//! ran with the 5 ignored). These `deserialize_with` functions read the whole array and
//! refuse any other length, so the error names the key and its line ("invalid length 7,
//! expected an array of exactly 6 entries").

use serde::de::{Deserialize, Deserializer, Error};

struct Exactly(usize);

impl serde::de::Expected for Exactly {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "an array of exactly {} entries", self.0)
    }
}

fn exact<E: Error, T, const N: usize>(v: Vec<T>) -> Result<[T; N], E> {
    let len = v.len();
    v.try_into()
        .map_err(|_| E::invalid_length(len, &Exactly(N)))
}

/// `[T; N]` from an array of exactly `N` entries.
pub fn array<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    exact(Vec::<T>::deserialize(d)?)
}

/// `Option<[T; N]>`: absent, or an array of exactly `N` entries.
pub fn option_array<'de, D, T, const N: usize>(d: D) -> Result<Option<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Option::<Vec<T>>::deserialize(d)?.map(exact).transpose()
}

/// `Vec<[T; N]>`: rows of exactly `N` entries each.
pub fn rows<'de, D, T, const N: usize>(d: D) -> Result<Vec<[T; N]>, D::Error>
where
    D: Deserializer<'de>,
    T: Deserialize<'de>,
{
    Vec::<Vec<T>>::deserialize(d)?
        .into_iter()
        .enumerate()
        .map(|(i, row)| {
            let len = row.len();
            row.try_into().map_err(|_| {
                D::Error::custom(format!(
                    "row {i}: invalid length {len}, expected an array of exactly {N} entries"
                ))
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    struct S {
        #[serde(deserialize_with = "super::array")]
        a: [f64; 3],
        #[serde(default, deserialize_with = "super::option_array")]
        o: Option<[f64; 2]>,
        #[serde(default, deserialize_with = "super::rows")]
        r: Vec<[f64; 2]>,
    }

    fn parse(text: &str) -> Result<S, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    #[test]
    fn exact_lengths_pass_and_others_are_named() {
        let s = parse("a = [1, 2, 3]\no = [4, 5]\nr = [[1, 2], [3, 4]]").unwrap();
        assert_eq!(
            (s.a, s.o, s.r.len()),
            ([1.0, 2.0, 3.0], Some([4.0, 5.0]), 2)
        );
        assert_eq!(parse("a = [1, 2, 3]").unwrap().o, None);
        for (text, needle) in [
            (
                "a = [1, 2, 3, 4]",
                "invalid length 4, expected an array of exactly 3 entries",
            ),
            (
                "a = [1, 2]",
                "invalid length 2, expected an array of exactly 3 entries",
            ),
            (
                "a = [1, 2, 3]\no = [1, 2, 3]",
                "invalid length 3, expected an array of exactly 2",
            ),
            (
                "a = [1, 2, 3]\nr = [[1, 2], [1, 2, 3]]",
                "row 1: invalid length 3",
            ),
        ] {
            let e = parse(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
    }
}
