//! DACE-style kriging (Lophaven, Nielsen & Søndergaard, DACE 2.5, 2002).
