//! Run independent jobs on a pool of threads (rayon), results in input order, with a
//! progress bar on stderr ([`crate::progress::bar`]).

use rayon::prelude::*;

/// `f` over `items` on `threads` threads; every job runs, and the first error in input
/// order wins.
pub fn map<T: Sync, R: Send>(
    label: &str,
    items: &[T],
    threads: usize,
    quiet: bool,
    f: impl Fn(&T) -> anyhow::Result<R> + Sync,
) -> anyhow::Result<Vec<R>> {
    let n = items.len();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.clamp(1, n.max(1)))
        .thread_name(|i| format!("lab-{i}"))
        .build()
        .map_err(|e| anyhow::anyhow!("starting the lab's threads: {e}"))?;
    let bar = crate::progress::bar(label, n as u64, quiet);
    let results: Vec<anyhow::Result<R>> = pool.install(|| {
        items
            .par_iter()
            .map(|x| {
                let r = f(x);
                bar.inc(1);
                r
            })
            .collect()
    });
    bar.finish();
    results.into_iter().collect()
}

#[cfg(test)]
mod tests {
    #[test]
    fn results_keep_input_order_and_errors_propagate() {
        let items: Vec<u64> = (0..50).collect();
        let r = super::map("t", &items, 3, true, |x| Ok(x * 2)).unwrap();
        assert_eq!(r, items.iter().map(|x| x * 2).collect::<Vec<_>>());
        let e = super::map("t", &items, 2, true, |x| {
            if *x == 7 {
                anyhow::bail!("seven")
            } else {
                Ok(*x)
            }
        });
        assert_eq!(e.unwrap_err().to_string(), "seven");
    }
}
