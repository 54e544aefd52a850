"""Step 1: lines of principal curvature (LPC) sketch and umbilics on the exact surface."""
