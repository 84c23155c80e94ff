"""The shared MuJoCo SMPL humanoid: skeleton table, model, state, batched env."""
