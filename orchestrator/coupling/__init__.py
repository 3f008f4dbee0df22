"""What the engines share about the coupled system: train layout and time grid, the wheel–rail
interface, the coupling algorithms and the observers (channel catalogue, recorders)."""
