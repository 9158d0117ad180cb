# Build, test and publish the book.
#
# The `build` job runs exactly what CI runs on a fresh machine, `bash .ci/run` (the README's two
# commands: `make test`, i.e. the unit tests and strict nbval; `make test-portable`, strict nbval
# again in a second floating-point environment of the same machine after a probe shows that it
# changes last bits there; then `make book`, the strict offline build of the verified outputs,
# then the headless-Chromium check of every page), in a
# Debian container, so that .ci/run's apt-get step (Chromium) works as it does on the project's
# machines.  The image is the official Python image on Debian bookworm: bookworm's own python3
# is 3.11.2, older than the 3.11.5 the pins need (book/status.ipynb lists the package that sets it).  Nothing in the build fetches a URL: the HTML in _build/html works from file:// and
# from any static server.  On a push to main, the `deploy` job publishes _build/html to GitHub
# Pages with the official Pages actions (Settings -> Pages -> Source: "GitHub Actions").
#
# The `readers` jobs run `make test` where readers rerun the notebooks: Linux x86-64, Linux arm64
# and macOS on Apple Silicon, each with CPython 3.11 from actions/setup-python (the latest 3.11.x;
# the pins need 3.11.5 or newer, checked first).  Their libm, numpy SIMD paths and OpenBLAS
# kernels differ from the build job's, so their nbval shows whether every printed number holds
# there too.  They publish nothing, and `deploy` does not wait for them.
name: book

on:
  push:
    branches: [main]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

concurrency:
  group: pages-${{ github.ref }}
  cancel-in-progress: false

jobs:
  build:
    runs-on: ubuntu-latest
    container:
      image: python:3.11-bookworm
    env:
      CI: "true"
      DEBIAN_FRONTEND: noninteractive
    steps:
      - name: Tools the Makefile needs (make, git, a C compiler; Python comes with the image)
        run: |
          apt-get update
          apt-get install -y --no-install-recommends make git ca-certificates gcc
          python3 --version
      - uses: actions/checkout@v4
      - name: Test, verify the stored outputs, build and check the book (.ci/run)
        run: bash .ci/run
      - name: Upload the pages
        if: github.event_name != 'pull_request'
        uses: actions/upload-pages-artifact@v3
        with:
          path: _build/html

  readers:
    name: make test (${{ matrix.name }})
    strategy:
      fail-fast: false
      matrix:
        include:
          - name: ubuntu x86-64
            os: ubuntu-latest
          - name: ubuntu arm64
            os: ubuntu-24.04-arm
          - name: macOS arm64
            os: macos-14
    runs-on: ${{ matrix.os }}
    timeout-minutes: 90
    env:
      CI: "true"
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip
          cache-dependency-path: requirements.txt
      - name: Python 3.11.5 or newer (the pins need it)
        run: |
          python3 --version
          python3 -c "import sys; sys.exit(0 if sys.version_info >= (3, 11, 5) else 'the pins need Python >= 3.11.5, this is ' + sys.version)"
      - name: Unit tests and strict nbval (make test)
        run: make test PYTHON=python3
      - name: This machine's floating-point stack (numpy SIMD, BLAS)
        if: always()
        run: test -x .venv/bin/python && .venv/bin/python -c "import platform, numpy; print(platform.platform()); numpy.show_runtime()" || true

  deploy:
    if: github.event_name != 'pull_request' && github.ref == 'refs/heads/main'
    needs: build
    runs-on: ubuntu-latest
    permissions:
      pages: write
      id-token: write
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - name: Publish to GitHub Pages
        id: deployment
        uses: actions/deploy-pages@v4
