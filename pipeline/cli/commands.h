// The subcommands of the `recon` executable. Each registers its options on a CLI11 app and returns
// the action to run after parsing; actions return the process exit code.
#pragma once

#include <functional>

namespace CLI {
class App;
}

namespace recon {

class Logger;

using Action = std::function<int()>;

Action AddRunCommand(CLI::App* app, Logger* log);
Action AddLocalizeCommand(CLI::App* app, Logger* log);
Action AddEvalCommand(CLI::App* app, Logger* log);
Action AddSynthCommand(CLI::App* app, Logger* log);
Action AddInspectCommand(CLI::App* app, Logger* log);
Action AddCompareCommand(CLI::App* app, Logger* log);
Action AddBatchCommand(CLI::App* app, Logger* log);
Action AddReportCommand(CLI::App* app, Logger* log);
Action AddGcCommand(CLI::App* app, Logger* log);
Action AddOverlayCommand(CLI::App* app, Logger* log);

}  // namespace recon
