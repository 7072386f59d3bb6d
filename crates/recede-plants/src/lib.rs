//! recede-plants
