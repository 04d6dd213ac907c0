"""Step 6: the MuJoCo scene, PD playback, outcome analysis and plots."""
