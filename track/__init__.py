"""Track geometry: what the wheels roll on (measured profiles, :mod:`track.profile`)."""
