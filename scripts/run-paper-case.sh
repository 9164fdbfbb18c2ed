#!/usr/bin/env bash
# Install pldem and run the paper's cracked plate (2501 particles) to complete failure.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install.sh
pldem run cases/cracked_plate.toml -o "${1:-out/cracked_plate}" --force
