// `atnet serve ...` runs the program atnet-serve with the same arguments (cmd_serve.cpp says why
// it is a program of its own).
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "commands.hpp"
#include "common.hpp"
#include "serve.hpp"

namespace atnet::cli {

std::string serve_program() {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const auto beside = self.parent_path() / "atnet-serve";
    if (std::filesystem::exists(beside, ec)) return beside.string();
  }
  return "atnet-serve";
}

int run_serve(const std::vector<std::string>& argv) {
  const std::string program = serve_program();
  std::vector<std::string> args = {program};
  args.insert(args.end(), argv.begin(), argv.end());
  std::vector<char*> c;
  for (auto& s : args) c.push_back(s.data());
  c.push_back(nullptr);
  std::fflush(stdout);
  ::execvp(program.c_str(), c.data());
  say("serve: cannot run " + program + ": " + std::strerror(errno) +
      " (atnet-serve is built and installed beside atnet)");
  return kExitFailed;
}

}  // namespace atnet::cli
