// AssociateByTime moved to pipeline/core/association.h: the decode stage pairs colour with depth by
// the same rule, and stages do not depend on eval. This header stays for the readers that still
// include it by its old path (pipeline/report/run_data.cc, tests/eval/association_test.cc).
#pragma once

#include "pipeline/core/association.h"
