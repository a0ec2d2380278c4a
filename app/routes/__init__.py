"""HTTP routes by audience: `participant` (the study flow) and `health`."""
