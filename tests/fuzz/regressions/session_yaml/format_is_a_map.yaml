format:
: