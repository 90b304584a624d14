//! A recording's file as it is written: what the MCAP writer has written since the last
//! closed chunk is held in memory ([`Staged`]), and [`Stage::commit`] writes it to the file
//! in one positioned write followed by a footer of its own. The file on disk therefore ends,
//! at every instant, in a complete record and an MCAP footer: a process killed at any
//! point leaves a file that the standard readers read without repair, up to the last
//! commit (a footer without a summary: readers read it linearly). The final commit writes
//! the writer's own summary and footer over the stand-in one.

use std::fs::File;
use std::io::{self, Seek, SeekFrom, Write};
use std::os::unix::fs::FileExt;
use std::sync::{Arc, Mutex, MutexGuard};

/// MCAP's magic, at both ends of a file.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Bytes of a stand-in footer with the magic after it.
const FOOTER_LEN: usize = 37;

/// A footer with no summary section (opcode 0x02, length 20, summary start 0, summary
/// offset start 0, summary CRC 0), then the magic: a reader finding it reads the file from
/// the start.
fn stand_in_footer() -> [u8; FOOTER_LEN] {
    let mut f = [0u8; FOOTER_LEN];
    f[0] = 0x02;
    f[1..9].copy_from_slice(&20u64.to_le_bytes());
    f[29..].copy_from_slice(MAGIC);
    f
}

/// What one write of a commit writes.
#[derive(Debug, Clone, PartialEq)]
enum Piece {
    /// A stand-in footer.
    StandIn,
    /// These bytes of what is pending.
    Pending(std::ops::Range<usize>),
}

/// The writes of a commit of `len` pending bytes at offset `at`, in order:
/// ([`Stage::commit`] says why this order).
fn writes(at: u64, len: usize) -> Vec<(u64, Piece)> {
    if at == 0 || len <= FOOTER_LEN {
        // Nothing on disk to keep readable (the header's first write), or too short to
        // split.
        return vec![(at, Piece::Pending(0..len))];
    }
    let foot = FOOTER_LEN as u64;
    vec![
        (at + len as u64, Piece::StandIn),
        (at + foot, Piece::Pending(FOOTER_LEN..len)),
        (at, Piece::Pending(0..FOOTER_LEN)),
    ]
}

/// The file and what is not yet in it.
pub(crate) struct Stage {
    file: File,
    /// Bytes of the file that are final.
    committed: u64,
    /// What the writer wrote after `committed`.
    pending: Vec<u8>,
    /// The writer's position.
    pos: u64,
}

impl Stage {
    /// Write what is pending, then a stand-in footer (`tail`) or nothing (the writer's own
    /// footer ends what is pending).
    ///
    /// A write that a kill interrupts stops part way (a regular file's write ends early
    /// on a fatal signal), so the bytes go in an order that keeps a footer at the file's end
    /// and a complete record sequence before the first footer at every instant: a stand-in
    /// footer beyond the new end first; then everything but the first [`FOOTER_LEN`] bytes,
    /// behind the old footer, which still ends what readers read; then those first bytes
    /// over the old footer; last, the file is cut at the new end. Only the two short
    /// writes, of 37 bytes each, leave a window a kill can tear.
    pub(crate) fn commit(&mut self, tail: bool) -> io::Result<()> {
        let n = self.pending.len() as u64;
        if tail {
            if n == 0 && self.committed > 0 {
                // The file already ends in this stand-in footer.
                return Ok(());
            }
            self.pending.extend_from_slice(&stand_in_footer());
        }
        let at = self.committed;
        for (off, w) in writes(at, self.pending.len()) {
            let bytes = match &w {
                Piece::StandIn => &stand_in_footer()[..],
                Piece::Pending(r) => &self.pending[r.clone()],
            };
            self.file.write_all_at(bytes, off)?;
        }
        let len = self.pending.len();
        self.file.set_len(at + len as u64)?;
        self.committed += n;
        self.pending.clear();
        Ok(())
    }

    /// Bytes that are in the file for good.
    pub(crate) fn committed(&self) -> u64 {
        self.committed
    }
}

/// The writer's side of a [`Stage`]: `Write + Seek` over the file's final bytes followed by
/// the pending ones. Writing before the committed end is an error (the MCAP writer only
/// seeks back within the chunk it has open, which is never committed).
#[derive(Clone)]
pub(crate) struct Staged(Arc<Mutex<Stage>>);

impl Staged {
    pub(crate) fn new(file: File) -> Self {
        Self(Arc::new(Mutex::new(Stage {
            file,
            committed: 0,
            pending: Vec::new(),
            pos: 0,
        })))
    }

    pub(crate) fn lock(&self) -> MutexGuard<'_, Stage> {
        // A panic while holding the lock leaves whole bytes behind; go on with them.
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }
}

impl Write for Staged {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let mut s = self.lock();
        let Some(off) = s.pos.checked_sub(s.committed) else {
            return Err(io::Error::other(
                "write before the committed end of the file",
            ));
        };
        let off = off as usize;
        if s.pending.len() < off {
            s.pending.resize(off, 0);
        }
        let overlap = (s.pending.len() - off).min(buf.len());
        s.pending[off..off + overlap].copy_from_slice(&buf[..overlap]);
        s.pending.extend_from_slice(&buf[overlap..]);
        s.pos += buf.len() as u64;
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Seek for Staged {
    fn seek(&mut self, to: SeekFrom) -> io::Result<u64> {
        let mut s = self.lock();
        let end = s.committed + s.pending.len() as u64;
        let new = match to {
            SeekFrom::Start(n) => Some(n),
            SeekFrom::End(d) => end.checked_add_signed(d),
            SeekFrom::Current(d) => s.pos.checked_add_signed(d),
        };
        s.pos = new.ok_or_else(|| io::Error::other("seek before the start of the file"))?;
        Ok(s.pos)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every state a kill can leave a commit in (after each write, and the long write cut
    /// at every byte; the two 37-byte writes taken as whole or not done) ends in a footer, keeps the committed bytes, and holds at `at` either
    /// the old footer or the whole new content: what readers read is the old file or the
    /// new one.
    #[test]
    fn a_commit_cut_short_anywhere_leaves_the_old_file_or_the_new_one() {
        let footer = stand_in_footer();
        let at = 100usize;
        for len in [FOOTER_LEN + 1, 80, 4096 + 37] {
            let new: Vec<u8> = (0..len).map(|i| (i % 251) as u8 + 1).collect();
            let mut old = vec![9u8; at];
            old.extend_from_slice(&footer);
            let ws = writes(at as u64, len);
            for done in 0..=ws.len() {
                // The first `done` writes whole, then the next cut after `cut` bytes.
                let (next, short) = ws.get(done).map_or((0, true), |(_, p)| match p {
                    Piece::StandIn => (FOOTER_LEN, true),
                    Piece::Pending(r) => (r.len(), r.len() <= FOOTER_LEN),
                });
                for cut in (0..=next).filter(|&c| !short || c == 0 || c == next) {
                    let mut f = old.clone();
                    let mut put = |off: u64, b: &[u8]| {
                        if b.is_empty() {
                            return;
                        }
                        let off = off as usize;
                        if f.len() < off + b.len() {
                            f.resize(off + b.len(), 0);
                        }
                        f[off..off + b.len()].copy_from_slice(b);
                    };
                    for (k, (off, p)) in ws.iter().enumerate().take(done + 1) {
                        let b = match p {
                            Piece::StandIn => &footer[..],
                            Piece::Pending(r) => &new[r.clone()],
                        };
                        put(*off, if k == done { &b[..cut] } else { b });
                    }
                    let shown = format!("len {len}, {done} writes, cut {cut}");
                    assert!(
                        f.ends_with(MAGIC) && f[f.len() - FOOTER_LEN] == 0x02,
                        "{shown}"
                    );
                    assert_eq!(&f[..at], &old[..at], "{shown}");
                    let head = &f[at..at + FOOTER_LEN];
                    assert!(
                        head == &footer[..] || f[at..at + len] == new[..],
                        "{shown}: neither the old footer nor the new bytes"
                    );
                }
            }
        }
    }

    #[test]
    fn the_file_ends_in_a_footer_after_every_commit_and_in_the_writers_own_at_the_end() {
        let dir = std::env::temp_dir().join(format!("staged-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.bin");
        let mut w = Staged::new(File::create(&path).unwrap());
        w.write_all(b"0123456789").unwrap();
        w.seek(SeekFrom::Start(2)).unwrap();
        w.write_all(b"ab").unwrap();
        w.seek(SeekFrom::End(0)).unwrap();
        w.lock().commit(true).unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(&on_disk[..10], b"01ab456789");
        assert_eq!(&on_disk[10..], &stand_in_footer());
        w.seek(SeekFrom::Start(3)).unwrap();
        assert!(w.write_all(b"x").is_err(), "committed bytes are final");
        w.seek(SeekFrom::End(0)).unwrap();
        w.write_all(&[7u8; 40]).unwrap();
        w.lock().commit(false).unwrap();
        let on_disk = std::fs::read(&path).unwrap();
        assert_eq!(on_disk.len(), 50);
        assert_eq!(&on_disk[10..], &[7u8; 40]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
