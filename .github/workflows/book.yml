# Build, test and publish the book.
#
# The `build` job runs exactly what CI runs on a fresh machine, `bash .ci/run` (the README's two
# commands: `make test`, i.e. the unit tests and strict nbval, then `make book`, the strict
# offline build of the verified outputs, then the headless-Chromium check of every page), in a
# Debian container, so that .ci/run's apt-get step (Chromium) works as it does on the project's
# machines.  The image is the official Python image on Debian bookworm: bookworm's own python3
# is 3.11.2, older than the 3.11.5 the pins need (book/status.ipynb lists the package that sets it).  Nothing in the build fetches a URL: the HTML in _build/html works from file:// and
# from any static server.  On a push to main, the `deploy` job publishes _build/html to GitHub
# Pages with the official Pages actions (Settings -> Pages -> Source: "GitHub Actions").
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
