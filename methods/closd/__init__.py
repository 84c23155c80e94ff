"""CLoSD (Tevet et al., ICLR 2025) with the harness's tracking expert: a kinematic text-to-motion
diffusion planner in DiP's style replanning from simulation ("CLoSD (ID tracker)"), and the
same planner open loop, tracked ("plan-then-track", the Kimodo++ row's analogue)
(docs/closd.md)."""
