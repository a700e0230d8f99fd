//! A second reader of the rows the trajectory logger writes (the MCAP log of `uam sim`): it
//! sees each row on the logger's thread, after its CSV line, so the simulation thread pays
//! nothing for it and the log is whole when the run ends.

use crate::trajectory::Row;

pub trait RowTap: Send + 'static {
    /// The run's next row, just written to the CSV.
    fn row(&mut self, row: &Row);
    /// No more rows: the run ended (`whole`), or the logger stopped on an error (a full disk),
    /// and then the reader drops what it wrote before this returns.
    fn end(self: Box<Self>, whole: bool);
}
