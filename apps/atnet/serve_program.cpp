// The program atnet-serve: `atnet serve`'s arguments (see serve.hpp).
#include <string>
#include <vector>

#include "serve.hpp"

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (!args.empty() && args[0] == "serve") args.erase(args.begin());  // (atnet-serve serve ...)
  return atnet::cli::serve_main(args);
}
