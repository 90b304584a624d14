//! Run independent jobs on all cores (`std::thread::scope`), results in input order, with
//! a progress bar on stderr.

use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// `f` over `items` on `threads` threads; the first error wins.
pub fn map<T: Sync, R: Send>(
    label: &str,
    items: &[T],
    threads: usize,
    quiet: bool,
    f: impl Fn(&T) -> anyhow::Result<R> + Sync,
) -> anyhow::Result<Vec<R>> {
    let n = items.len();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<anyhow::Result<R>>>> = Mutex::new((0..n).map(|_| None).collect());
    let bar = |k: usize| {
        if quiet {
            return;
        }
        let w = 30;
        let filled = (k * w).checked_div(n).unwrap_or(w);
        let mut e = std::io::stderr().lock();
        let _ = write!(
            e,
            "\r{label:14} [{}{}] {k}/{n}",
            "#".repeat(filled),
            " ".repeat(w - filled)
        );
        if k == n {
            let _ = writeln!(e);
        }
        let _ = e.flush();
    };
    bar(0);
    std::thread::scope(|s| {
        for _ in 0..threads.clamp(1, n.max(1)) {
            s.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= n {
                    break;
                }
                let r = f(&items[i]);
                if let Ok(mut g) = results.lock() {
                    g[i] = Some(r);
                }
                bar(done.fetch_add(1, Ordering::Relaxed) + 1);
            });
        }
    });
    results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker panicked"))?
        .into_iter()
        .map(|r| r.unwrap_or_else(|| Err(anyhow::anyhow!("job not run"))))
        .collect()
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
