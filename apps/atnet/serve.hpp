// atnet serve: the command (cmd_serve.cpp, in the program atnet-serve) and how the atnet
// program hands it over (serve_exec.cpp).
#pragma once

#include <string>
#include <vector>

namespace atnet::cli {

/// The serve command itself; `argv` are its arguments (after "serve").
int serve_main(const std::vector<std::string>& argv);

/// Where atnet-serve is: beside the running program, else on PATH ("atnet-serve").
std::string serve_program();

}  // namespace atnet::cli
