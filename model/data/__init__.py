"""Trials and signals: trial files, excitation signals, wave spectra, metrics, the bench
emulator and the scoring of a model on a trial."""
