//! The closest valid name to a misspelt one (edit distance), for "did you mean" hints.

/// Levenshtein distance between `a` and `b`, case-insensitive (a key typed `Input_Deadline_ms`
/// is still that key's typo).
pub fn distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.to_lowercase().chars().collect();
    let b: Vec<char> = b.to_lowercase().chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut row = vec![0; b.len() + 1];
    for (i, ca) in a.iter().enumerate() {
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let substitute = prev[j] + usize::from(ca != cb);
            row[j + 1] = substitute.min(prev[j + 1] + 1).min(row[j] + 1);
        }
        std::mem::swap(&mut prev, &mut row);
    }
    prev[b.len()]
}

/// The candidate nearest to `name`, when it is near enough to be a typo of it: at most a third
/// of the name's length in edits (at least 2), so that `alrt` suggests `alert` but `foo` does not
/// suggest `fk`.
pub fn closest<'a, I, S>(name: &str, candidates: I) -> Option<String>
where
    I: IntoIterator<Item = S>,
    S: AsRef<str> + 'a,
{
    let limit = (name.chars().count() / 3).max(2);
    candidates
        .into_iter()
        .map(|c| (distance(name, c.as_ref()), c.as_ref().to_owned()))
        .filter(|(d, c)| *d <= limit && *d < c.chars().count())
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances() {
        assert_eq!(distance("", ""), 0);
        assert_eq!(distance("alrt", "alert"), 1);
        assert_eq!(distance("isolaton", "isolation"), 1);
        assert_eq!(distance("kitten", "sitting"), 3);
        assert_eq!(distance("Tick_MS", "tick_ms"), 0);
    }

    #[test]
    fn typos_are_matched_and_strangers_are_not() {
        let tables = ["isolation", "alert", "acquire", "fk", "distance"];
        assert_eq!(closest("alrt", tables).as_deref(), Some("alert"));
        assert_eq!(closest("isolaton", tables).as_deref(), Some("isolation"));
        assert_eq!(closest("distnce", tables).as_deref(), Some("distance"));
        assert_eq!(closest("foo", tables), None);
        assert_eq!(closest("xy", tables), None);
        let keys = ["input_deadline_ms", "tick_ms", "health_stage"];
        assert_eq!(
            closest("input_deadlne_ms", keys).as_deref(),
            Some("input_deadline_ms")
        );
        assert_eq!(
            closest("mok", ["mock", "replay", "kortex"]).as_deref(),
            Some("mock")
        );
    }
}
