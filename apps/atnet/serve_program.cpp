// The program atnet-serve: `atnet serve`'s arguments (see serve.hpp).
#include <string>
#include <vector>

#include "serve.hpp"

int main(int argc, char** argv) {
  return atnet::cli::serve_main(std::vector<std::string>(argv + 1, argv + argc));
}
