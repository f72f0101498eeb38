# Deliberately sloppy but valid: the linter reports only warnings here, which must still fail.
from debian:bookworm-slim
MAINTAINER nobody
RUN echo hello
