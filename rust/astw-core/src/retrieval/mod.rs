//! Retrieval: the buffered events and how a window finds its own among them. Each file
//! depends only on those listed before it: `buckets` (the patch-ordered events), `tally` (a
//! tick's moving events counted by patch), `select` (a window's runs of them), `lease` (a
//! window's claim on the buckets, or its copy), `log` (the whole buffer, which trims what
//! neither the clock nor a live window needs; its bucket work runs in `bands`, on one thread
//! or several) and `index` (a recording grouped by patch once, for parallel rendering).

pub(crate) mod bands;
pub(crate) mod buckets;
pub(crate) mod index;
pub(crate) mod lease;
pub(crate) mod log;
pub(crate) mod select;
pub(crate) mod tally;
