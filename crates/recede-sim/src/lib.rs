//! recede-sim
