//! The trial journal of a run (issue #30, item 3: out of the CLI): every finished trial is
//! appended as one JSON line ([`super::experiment::to_jsonl_line`]) and flushed at once, so an
//! interrupted run loses nothing and `eval --resume` picks it up
//! ([`super::experiment::read_jsonl`]). Generic over the writer: the CLI gives it a file, tests
//! a buffer.

use super::experiment::{Experiment, TrialRecord, to_jsonl_line};
use std::io::Write;
use std::sync::{Mutex, PoisonError};

/// A journal being written; shared by the worker threads (each record under a lock).
pub struct Journal<W: Write> {
    out: Mutex<W>,
    /// The first write that failed: the run goes on, and the caller reports it at the end.
    error: Mutex<Option<std::io::Error>>,
}

impl<W: Write> Journal<W> {
    /// A journal on `out` that starts with the records `kept` from an earlier run (rewritten,
    /// so a torn last line is dropped).
    ///
    /// # Errors
    /// The first write or flush that fails.
    pub fn new(mut out: W, e: &Experiment, kept: &[TrialRecord]) -> std::io::Result<Self> {
        for r in kept {
            writeln!(out, "{}", to_jsonl_line(e, r))?;
        }
        out.flush()?;
        Ok(Self { out: Mutex::new(out), error: Mutex::new(None) })
    }

    /// Appends trial `r` and flushes; a failure is kept for [`Self::finish`].
    pub fn record(&self, e: &Experiment, r: &TrialRecord) {
        let line = to_jsonl_line(e, r);
        let mut out = self.out.lock().unwrap_or_else(PoisonError::into_inner);
        if let Err(err) = writeln!(out, "{line}").and_then(|()| out.flush()) {
            self.error.lock().unwrap_or_else(PoisonError::into_inner).get_or_insert(err);
        }
    }

    /// The end of the run: the writer back, or the first write that failed.
    ///
    /// # Errors
    /// That write's error.
    pub fn finish(self) -> std::io::Result<W> {
        match self.error.into_inner().unwrap_or_else(PoisonError::into_inner) {
            Some(err) => Err(err),
            None => Ok(self.out.into_inner().unwrap_or_else(PoisonError::into_inner)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::Avoider;
    use crate::control::DrlCascade;
    use crate::eval::experiment::{read_jsonl, run_resumable};
    use crate::eval::tables::{Table, cells};
    use crate::vehicle::{Quadrotor, VehicleParams};

    /// A writer that fails after `ok` writes.
    struct Failing {
        ok: usize,
        buf: Vec<u8>,
    }

    impl Write for Failing {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.ok == 0 {
                return Err(std::io::Error::other("disk full"));
            }
            self.ok -= 1;
            self.buf.extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn what_is_journalled_resumes_to_the_same_records_and_a_failed_write_is_reported() {
        let model = Quadrotor::new(VehicleParams::cf2x());
        let cascade = DrlCascade::shipped(model.clone());
        let base = crate::control::AvoidParams::default();
        let fp = [Avoider::Fieldpilot];
        let e = Experiment { cells: cells(Table::Single, &base, &[], &fp), trials: 2, seed: 4, threads: 1 };
        let j = Journal::new(Vec::new(), &e, &[]).unwrap();
        let records = run_resumable(&model, &cascade, &e, Vec::new(), &|r| j.record(&e, r), &|_, _| {});
        let text = String::from_utf8(j.finish().unwrap()).unwrap();
        let read = read_jsonl(&e, &text);
        assert_eq!((read.records.len(), read.unreadable, read.foreign.len()), (records.len(), 0, 0));
        // Kept records are written first, as they were.
        let again = Journal::new(Vec::new(), &e, &read.records).unwrap().finish().unwrap();
        assert_eq!(read_jsonl(&e, &String::from_utf8(again).unwrap()).records.len(), records.len());
        // A write that fails is kept, the run goes on, and the end says so.
        let j = Journal::new(Failing { ok: 1, buf: Vec::new() }, &e, &[]).unwrap();
        for r in &records {
            j.record(&e, r);
        }
        assert_eq!(j.finish().err().map(|e| e.to_string()), Some("disk full".into()));
    }
}
