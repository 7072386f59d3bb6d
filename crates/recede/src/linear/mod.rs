//! Linear MPC (Chapter 3, Appendix B.1.1).
