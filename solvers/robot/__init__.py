"""Step 3: the robot. Descriptions (one per robot), model writers, the sitting posture (build), chair re-posing and COM identification."""
