"""Engineering tools around the runtime: recording the frames a pair perceives, rendering training frames of packing."""
