#include "args.hpp"

#include "atnet/graph/options.hpp"

namespace atnet::cli {

Args::Args(const std::vector<std::string>& argv, std::set<std::string> flags,
           std::set<std::string> options)
    : flags_(std::move(flags)), options_(std::move(options)) {
  bool only_positional = false;
  for (std::size_t i = 0; i < argv.size(); ++i) {
    const std::string& a = argv[i];
    if (only_positional || a.size() < 2 || a[0] != '-' || (a[1] != '-' && !std::isalpha(a[1]))) {
      positional_.push_back(a);
      continue;
    }
    if (a == "--") {
      only_positional = true;
      continue;
    }
    std::string name = a.substr(a[1] == '-' ? 2 : 1);
    if (name == "h") name = "help";
    std::optional<std::string> value;
    if (auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    if (flags_.count(name)) {
      if (value) {
        error_ = "option --" + name + " takes no value";
        return;
      }
      flags_seen_.insert(name);
    } else if (options_.count(name)) {
      if (!value) {
        if (i + 1 >= argv.size()) {
          error_ = "option --" + name + " needs a value";
          return;
        }
        value = argv[++i];
      }
      values_.emplace(name, *value);
    } else {
      error_ = "unknown option '" + a + "'";
      return;
    }
  }
}

std::optional<std::string> Args::option(const std::string& name) const {
  auto [b, e] = values_.equal_range(name);
  if (b == e) return std::nullopt;
  return std::prev(e)->second;
}

std::vector<std::string> Args::all(const std::string& name) const {
  std::vector<std::string> v;
  auto [b, e] = values_.equal_range(name);
  for (auto it = b; it != e; ++it) v.push_back(it->second);
  return v;
}

namespace {
std::optional<double> parse_number(const std::string& s) {
  auto d = atnet::graph::parse_number_option("", s);
  if (!d) return std::nullopt;
  return *d;
}
}  // namespace

std::optional<double> Args::number(const std::string& name) {
  auto v = option(name);
  if (!v) return std::nullopt;
  auto d = atnet::graph::parse_number_option("--" + name, *v);
  if (!d) return error_ = d.error().message, std::nullopt;
  return *d;
}

std::optional<std::vector<double>> Args::numbers(const std::string& name) {
  auto v = option(name);
  if (!v) return std::nullopt;
  std::vector<double> out;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = v->find(',', start);
    const std::string item = v->substr(start, comma == std::string::npos ? comma : comma - start);
    const auto d = parse_number(item);
    if (!d) {
      error_ = "option --" + name + ": '" + item + "' in '" + *v + "' is not a number";
      return std::nullopt;
    }
    out.push_back(*d);
    if (comma == std::string::npos) return out;
    start = comma + 1;
  }
}

}  // namespace atnet::cli
