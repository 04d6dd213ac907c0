"""Step 1-2: the human demonstration. Readers (C3D, TRC, OpenSim .mot), the clip, events (seat-off, rises), frames, marker sets, the segment model (COM, ZMP, scaling) and the demonstrators."""
