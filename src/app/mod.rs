//! The live application: configuration, tasks, recorder.
