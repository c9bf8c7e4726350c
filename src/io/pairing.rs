//! TUM's `associate.py` matching, the one used everywhere two timestamp lists are paired:
//! depth with colour (TUM folders, `.oni` recordings) and an estimate with its ground truth
//! (`arlight eval`).

/// Pairs the timestamps of `a` with those of `b` (seconds) as TUM's `associate.py`: the
/// candidates are all pairs with `|a_i - b_j| < max_dt`, taken greedily from the smallest
/// difference, each entry used at most once. Equal differences are taken in the order of
/// `a`'s timestamp, then `b`'s, then the indices. Returns `(i, j)` index pairs sorted by `a`'s
/// timestamp (then by `i`). Neither list needs to be sorted.
pub fn associate(a: &[f64], b: &[f64], max_dt: f64) -> Vec<(usize, usize)> {
    let mut sorted_b: Vec<(f64, usize)> = b.iter().copied().zip(0..).collect();
    sorted_b.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let mut candidates: Vec<(f64, usize, usize)> = Vec::new();
    for (i, &ta) in a.iter().enumerate() {
        let start = sorted_b.partition_point(|&(tb, _)| tb <= ta - max_dt);
        for &(tb, j) in sorted_b[start..]
            .iter()
            .take_while(|&&(tb, _)| tb < ta + max_dt)
        {
            let dt = (ta - tb).abs();
            if dt < max_dt {
                candidates.push((dt, i, j));
            }
        }
    }
    candidates.sort_by(|x, y| {
        x.0.total_cmp(&y.0)
            .then(a[x.1].total_cmp(&a[y.1]))
            .then(b[x.2].total_cmp(&b[y.2]))
            .then(x.1.cmp(&y.1))
            .then(x.2.cmp(&y.2))
    });
    let (mut used_a, mut used_b) = (vec![false; a.len()], vec![false; b.len()]);
    let mut pairs = Vec::new();
    for (_, i, j) in candidates {
        if !used_a[i] && !used_b[j] {
            used_a[i] = true;
            used_b[j] = true;
            pairs.push((i, j));
        }
    }
    pairs.sort_by(|x, y| a[x.0].total_cmp(&a[y.0]).then(x.0.cmp(&y.0)));
    pairs
}
