"""What runs nodes: clocks, the lockstep and real-time loops, processes and their supervision."""
