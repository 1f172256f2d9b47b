"""The exercise runtime: sources on the bus, the student's process, recording."""
