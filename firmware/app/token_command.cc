// `fathom token`: print the device's control token (created on first use, kept beside the config).
#include "firmware/app/commands.h"
#include "firmware/web/control_token.h"

#include <CLI/CLI.hpp>

#include <filesystem>
#include <iostream>
#include <memory>
#include <string>

namespace fathom {

void RegisterTokenCommands(CLI::App& app) {
  struct Args {
    std::string config = "/etc/fathom/fathom.yaml";
    std::string token_file;
    bool regenerate = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* token = app.add_subcommand(
      "token", "Print the control token a phone needs to start and stop surveys");
  token->add_option("--config", args->config, "The daemon's config; the token sits beside it");
  token->add_option("--token-file", args->token_file, "The token file (overrides --config)");
  token->add_flag("--regenerate", args->regenerate,
                  "Replace the token (phones holding the old one can then only view)");
  token->callback([args] {
    const std::filesystem::path path = args->token_file.empty()
                                           ? ControlTokenPathForConfig(args->config)
                                           : std::filesystem::path(args->token_file);
    std::error_code ec;
    if (args->regenerate) std::filesystem::remove(path, ec);
    std::string value, error;
    if (!LoadOrCreateControlToken(path, &value, &error)) {
      std::cerr << "error: " << error << "\n";
      throw CLI::RuntimeError(1);
    }
    std::cout << value << "\n";
  });
}

}  // namespace fathom
