//! Experiment records and the HTML report (in progress).
