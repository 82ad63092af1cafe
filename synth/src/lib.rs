//! carp-synth: nuPlan-format logs and maps, generated.
