//! Words for people: the closest name to a misspelt one.

/// The closest candidate by edit distance (transpositions count once), if it is close enough
/// to be a typo: at most one edit per three characters.
pub fn did_you_mean<'a>(
    name: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    candidates
        .into_iter()
        .map(|c| (strsim::damerau_levenshtein(name, c), c))
        .filter(|(d, c)| *d <= (name.len().max(c.len()) / 3).max(1))
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn suggests_the_closest_key() {
        assert_eq!(
            did_you_mean("crop_szie", ["seed", "crop_size", "frames"]),
            Some("crop_size")
        );
        assert_eq!(did_you_mean("bx", ["unit", "box"]), Some("box"));
        assert_eq!(did_you_mean("zzz", ["seed", "crop_size"]), None);
    }
}
