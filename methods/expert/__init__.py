"""The Phys-GT expert as a reference row: the tracking expert tracking each episode's own
library clip from the neutral pose, one attempt, no rewinds, through the same rollout loop as
every method (and so under the same pushes)."""
