//! Classical baselines (ROCKET, MiniROCKET, KNN-DTW, clustering) land here with their issues.
