#!/usr/bin/env bash
# Create .venv and install ridegym with its training, render, development and cluster (Ray) extras.
# torch==2.13.0 first: its CPU wheel lies on this machine; an open range would pull a CUDA build.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet "torch==2.13.0"
.venv/bin/python -m pip install --quiet -e ".[train,render,dev,cluster]"
