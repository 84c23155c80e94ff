#!/bin/sh
# What one training iteration of each learned row's cpu config costs on this machine: 150 (PDP
# and MIND again: 300) iterations of every stage, one torch thread, one after another, each
# into /tmp/rates/NAME; seconds per iteration are read from each stage's progress bar in
# /tmp/rates/NAME.log. Run from the checkout with the package installed and runs/physgt there
# (results/budget/README.md: the figures and the load they were timed under).
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
mkdir -p /tmp/rates
t() { name=$1; shift; rm -rf /tmp/rates/$name; harness train --config cpu --data runs/physgt --out /tmp/rates/$name "$@" > /tmp/rates/$name.log 2>&1; echo "$name done $(date +%T)"; }
t mind --method mind --set vae_iters=150 --set iters=150
t pdp --method pdp --set iters=150
t pdp_crossattn --method pdp --set iters=150 --set text_cond=crossattn
t uniphys --method uniphys --set vae_iters=150 --set iters=150
t uniphys_raw --method uniphys --set vae_iters=150 --set iters=150 --set action_space=raw
t closd --method closd --set iters=150
t pdp2 --method pdp --set iters=300
t mind2 --method mind --set vae_iters=50 --set iters=300
