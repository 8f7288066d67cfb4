//! The plant's log written as it flies: rows gather in a buffer in the real-time loop and go
//! in chunks to a writer thread, which appends them to `log.csv` and flushes, so that a plant
//! killed mid-flight leaves its log up to the last chunk (at most [`LogStream::CHUNK_S`] of
//! simulated time is lost). The loop neither formats nor writes, and allocates nothing once
//! the buffers exist: they circulate between the loop and the writer. The text is that of
//! [`plant::sim::Log::to_csv`], byte for byte (lockstep runs give identical files).

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use crossbeam_channel::{Receiver, Sender};

/// Buffers circulating between the loop and the writer.
const BUFFERS: usize = 3;

/// `log.csv`, written behind the loop.
pub struct LogStream {
    current: Vec<f64>,
    /// Values per chunk: the rows of [`Self::CHUNK_S`] at the log rate.
    chunk_len: usize,
    full: Option<Sender<Vec<f64>>>,
    spare: Receiver<Vec<f64>>,
    writer: Option<JoinHandle<Result<(), String>>>,
    path: PathBuf,
}

impl LogStream {
    /// Simulated time per chunk handed to the writer, s.
    pub const CHUNK_S: f64 = 0.1;

    /// Creates (truncates) `path` with the header `columns` and starts the writer, for rows
    /// logged at `log_rate_hz` of simulated time.
    pub fn create(path: &Path, columns: &[String], log_rate_hz: f64) -> Result<Self, String> {
        let rows_per_chunk = (Self::CHUNK_S * log_rate_hz).ceil().max(1.0) as usize;
        let fail = |e: std::io::Error| format!("{}: {e}", path.display());
        let mut file = std::io::BufWriter::new(std::fs::File::create(path).map_err(fail)?);
        std::io::Write::write_all(&mut file, format!("{}\n", columns.join(",")).as_bytes())
            .and_then(|()| file.flush())
            .map_err(fail)?;
        let width = columns.len();
        let capacity = width * rows_per_chunk;
        let (full_tx, full_rx) = crossbeam_channel::bounded::<Vec<f64>>(BUFFERS);
        let (spare_tx, spare_rx) = crossbeam_channel::bounded::<Vec<f64>>(BUFFERS);
        for _ in 1..BUFFERS {
            let _ = spare_tx.send(Vec::with_capacity(capacity));
        }
        let shown = path.display().to_string();
        let writer = std::thread::Builder::new()
            .name("gtm-log".into())
            .spawn(move || {
                let mut line = String::new();
                for mut chunk in full_rx {
                    for row in chunk.chunks(width) {
                        line.clear();
                        for (k, v) in row.iter().enumerate() {
                            if k > 0 {
                                line.push(',');
                            }
                            let _ = write!(line, "{v:e}");
                        }
                        line.push('\n');
                        file.write_all(line.as_bytes()).map_err(|e| format!("{shown}: {e}"))?;
                    }
                    file.flush().map_err(|e| format!("{shown}: {e}"))?;
                    chunk.clear();
                    let _ = spare_tx.send(chunk);
                }
                Ok(())
            })
            .map_err(|e| format!("log writer thread: {e}"))?;
        Ok(Self {
            current: Vec::with_capacity(capacity),
            chunk_len: capacity,
            full: Some(full_tx),
            spare: spare_rx,
            writer: Some(writer),
            path: path.to_path_buf(),
        })
    }

    /// The buffer the loop appends rows to (whole rows of the header's width).
    pub fn rows(&mut self) -> &mut Vec<f64> {
        &mut self.current
    }

    /// Once a chunk's rows are in, hands them to the writer, when a spare buffer is back (a
    /// writer that lags keeps the loop's buffer growing instead of blocking it). Call after
    /// each row.
    pub fn hand_over(&mut self) {
        if self.current.len() < self.chunk_len {
            return;
        }
        let (Some(full), Ok(spare)) = (&self.full, self.spare.try_recv()) else { return };
        let chunk = std::mem::replace(&mut self.current, spare);
        let _ = full.send(chunk);
    }

    /// Writes the rest and waits for the writer.
    pub fn finish(mut self) -> Result<(), String> {
        let rest = std::mem::take(&mut self.current);
        if let Some(full) = self.full.take() {
            if !rest.is_empty() {
                let _ = full.send(rest);
            }
        }
        match self.writer.take().map(JoinHandle::join) {
            Some(Ok(result)) => result,
            Some(Err(_)) => Err(format!("{}: the log writer failed", self.path.display())),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_streamed_log_is_the_text_of_the_whole_log() {
        let dir = std::env::temp_dir().join(format!("gtm_log_stream_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("log.csv");
        let columns: Vec<String> = ["time_s", "x", "y"].iter().map(|s| s.to_string()).collect();
        // 4 rows per chunk: 23 rows are five chunks and three rows for the end.
        let mut stream = LogStream::create(&path, &columns, 40.0).unwrap();
        let mut rows = Vec::new();
        for k in 0..23 {
            let row = [k as f64 * 1e-3, (k as f64).sin(), -1.0 / (k as f64 + 0.5)];
            stream.rows().extend_from_slice(&row);
            rows.push(row.to_vec());
            stream.hand_over();
        }
        stream.finish().unwrap();
        let expected = plant::sim::Log { columns, rows }.to_csv();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), expected);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
