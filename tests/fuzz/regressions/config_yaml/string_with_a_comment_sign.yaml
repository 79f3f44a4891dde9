loop_closure:
  vocabulary: "a #b"
