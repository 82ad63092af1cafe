//! carp-train
