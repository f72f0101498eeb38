# Deliberately broken: the linter must report errors here.
FROM debian:bookworm-slim
RUNN echo misspelt
HEALTHCHECK CMD
USER
