//! Speed versus quality studies (work in progress).
