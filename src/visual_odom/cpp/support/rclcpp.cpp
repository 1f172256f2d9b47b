// visual_odom's rclcpp subset over rcl: contexts, nodes, entities, one executor, logging.
#include "rclcpp/rclcpp.hpp"

#include <rcl/error_handling.h>
#include <rcl/graph.h>
#include <rcl/wait.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <sys/prctl.h>
#include <unistd.h>
#include <thread>

namespace rclcpp {

namespace {
std::atomic<bool> g_signalled{false};
std::atomic<bool> g_handlers_installed{false};
std::mutex g_log_mutex;

/// Wait sets are woken at least this often, so a signal (which only sets a flag) is noticed.
constexpr std::chrono::milliseconds kSignalPoll{50};

void on_signal(int) { g_signalled = true; }

/// Clean-up calls: nothing to do about a failure but forget it.
void release(rcl_ret_t ret) {
  if (ret != RCL_RET_OK) rcl_reset_error();
}

/// As runtime/student_main.py: SIGTERM when the runtime that started us dies, even by SIGKILL,
/// so no student binary outlives it (Linux's PR_SET_PDEATHSIG); a runtime gone before this line
/// is caught by the parent check. Outside the runtime (no VISUAL_ODOM_RUNTIME_PID) nothing happens.
const bool g_ends_with_runtime = [] {
  const char* runtime_pid = std::getenv("VISUAL_ODOM_RUNTIME_PID");
  if (runtime_pid == nullptr) return false;
  prctl(PR_SET_PDEATHSIG, SIGTERM);
  if (getppid() != static_cast<pid_t>(std::atoll(runtime_pid))) std::raise(SIGTERM);
  return true;
}();

/// The runtime reads the student's output from a pipe: line by line, not in 4 kB blocks.
const bool g_line_buffered = [] { return std::setvbuf(stdout, nullptr, _IOLBF, 0) == 0; }();

int64_t system_now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

detail::Severity threshold() {
  static const detail::Severity level = [] {
    const char* env = std::getenv("VISUAL_ODOM_LOG_LEVEL");
    std::string value = env ? env : "info";
    if (value == "debug") return detail::Severity::Debug;
    if (value == "warn") return detail::Severity::Warn;
    if (value == "error") return detail::Severity::Error;
    return detail::Severity::Info;
  }();
  return level;
}
}  // namespace

// ---------------------------------------------------------------- time, logging
Time Clock::now() const { return Time(system_now_ns()); }

Logger get_logger(const std::string& name) { return Logger(name); }

namespace detail {
bool enabled(Severity severity) { return severity >= threshold(); }

void log(Severity severity, const Logger& logger, const std::string& message) {
  const char* name = "INFO";
  switch (severity) {
    case Severity::Debug: name = "DEBUG"; break;
    case Severity::Info: name = "INFO"; break;
    case Severity::Warn: name = "WARN"; break;
    case Severity::Error: name = "ERROR"; break;
    case Severity::Fatal: name = "FATAL"; break;
  }
  int64_t now = system_now_ns();
  std::lock_guard<std::mutex> lock(g_log_mutex);
  // rclcpp's default console format: [SEVERITY] [seconds.nanoseconds] [logger]: message
  std::fprintf(stderr, "[%s] [%lld.%09lld] [%s]: %s\n", name, static_cast<long long>(now / 1000000000LL),
               static_cast<long long>(now % 1000000000LL), logger.get_name(), message.c_str());
  std::fflush(stderr);
}

std::string format(const char* fmt, ...) {
  va_list args;
  va_start(args, fmt);
  va_list copy;
  va_copy(copy, args);
  int size = std::vsnprintf(nullptr, 0, fmt, copy);
  va_end(copy);
  std::string text(size > 0 ? static_cast<size_t>(size) : 0, '\0');
  if (size > 0) std::vsnprintf(text.data(), text.size() + 1, fmt, args);
  va_end(args);
  return text;
}

bool throttle(int64_t* last_ns, int64_t now_ns, double period_ms) {
  if (*last_ns != 0 && static_cast<double>(now_ns - *last_ns) < period_ms * 1e6) return false;
  *last_ns = now_ns;
  return true;
}

void install_signal_handlers() {
  if (g_handlers_installed.exchange(true)) return;
  struct sigaction action {};
  action.sa_handler = on_signal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

bool signalled() { return g_signalled; }

void check(rcl_ret_t ret, const char* what) {
  if (ret == RCL_RET_OK) return;
  std::string message = std::string(what) + " failed: " + rcl_get_error_string().str;
  rcl_reset_error();
  throw std::runtime_error(message);
}

builtin_interfaces::msg::Time now_stamp() { return Time(system_now_ns()); }
}  // namespace detail

// ---------------------------------------------------------------- context
Context::Context() : context_(rcl_get_zero_initialized_context()), options_(rcl_get_zero_initialized_init_options()) {}

Context::~Context() {
  shutdown("context destroyed");
  // Finalised only here, when no node holds the context any more (rcl refuses before).
  if (initialised_) {
    release(rcl_context_fini(&context_));
    release(rcl_init_options_fini(&options_));
  }
}

void Context::init(int argc, char const* const* argv) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (initialised_) throw std::runtime_error("rclcpp::init: this context is already initialised");
  detail::install_signal_handlers();
  detail::check(rcl_init_options_init(&options_, rcl_get_default_allocator()), "rcl_init_options_init");
  detail::check(rcl_init(argc, argv, &options_, &context_), "rcl_init");
  initialised_ = true;
  // `--ros-args -p name:=value` (the only ROS argument this subset reads).
  bool ros_args = false;
  for (int i = 1; i < argc; ++i) {
    std::string arg = argv[i];
    if (arg == "--ros-args") {
      ros_args = true;
    } else if (arg == "--") {
      ros_args = false;
    } else if (ros_args && (arg == "-p" || arg == "--param") && i + 1 < argc) {
      std::string pair = argv[++i];
      size_t sep = pair.find(":=");
      if (sep != std::string::npos) overrides_[pair.substr(0, sep)] = pair.substr(sep + 2);
    }
  }
}

bool Context::is_valid() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return initialised_ && !shut_down_ && !detail::signalled();
}

bool Context::shutdown(const std::string&) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!initialised_ || shut_down_) return false;
  shut_down_ = true;
  if (rcl_context_is_valid(&context_)) release(rcl_shutdown(&context_));
  return true;
}

rcl_context_t* Context::get_rcl_context() { return &context_; }

namespace contexts {
Context::SharedPtr get_global_default_context() {
  static Context::SharedPtr context = std::make_shared<Context>();
  return context;
}
}  // namespace contexts

void init(int argc, char const* const* argv) { contexts::get_global_default_context()->init(argc, argv); }

bool ok(Context::SharedPtr context) {
  return (context ? context : contexts::get_global_default_context())->is_valid();
}

bool shutdown(Context::SharedPtr context, const std::string& reason) {
  return (context ? context : contexts::get_global_default_context())->shutdown(reason);
}

void sleep_for(std::chrono::nanoseconds duration, Context::SharedPtr context) {
  auto end = std::chrono::steady_clock::now() + duration;
  while (ok(context)) {
    auto left = end - std::chrono::steady_clock::now();
    if (left <= std::chrono::nanoseconds(0)) return;
    std::this_thread::sleep_for(std::min<std::chrono::nanoseconds>(left, kSignalPoll));
  }
}

// ---------------------------------------------------------------- QoS
QoS::QoS(size_t depth) : profile_(rmw_qos_profile_default) { profile_.depth = depth; }
QoS::QoS(const KeepLast& history) : QoS(history.depth) {}
QoS::QoS(const KeepAll&) : QoS(size_t{0}) { keep_all(); }
QoS& QoS::keep_last(size_t depth) {
  profile_.history = RMW_QOS_POLICY_HISTORY_KEEP_LAST;
  profile_.depth = depth;
  return *this;
}
QoS& QoS::keep_all() {
  profile_.history = RMW_QOS_POLICY_HISTORY_KEEP_ALL;
  profile_.depth = 0;
  return *this;
}
QoS& QoS::reliable() {
  profile_.reliability = RMW_QOS_POLICY_RELIABILITY_RELIABLE;
  return *this;
}
QoS& QoS::best_effort() {
  profile_.reliability = RMW_QOS_POLICY_RELIABILITY_BEST_EFFORT;
  return *this;
}
QoS& QoS::transient_local() {
  profile_.durability = RMW_QOS_POLICY_DURABILITY_TRANSIENT_LOCAL;
  return *this;
}
QoS& QoS::durability_volatile() {
  profile_.durability = RMW_QOS_POLICY_DURABILITY_VOLATILE;
  return *this;
}
SensorDataQoS::SensorDataQoS() : QoS(size_t{5}) { profile_ = rmw_qos_profile_sensor_data; }
SystemDefaultsQoS::SystemDefaultsQoS() : QoS(size_t{10}) { profile_ = rmw_qos_profile_default; }

// ---------------------------------------------------------------- entities
detail::NodeHandle::~NodeHandle() {
  release(rcl_node_fini(&node));
}

PublisherBase::PublisherBase(std::shared_ptr<detail::NodeHandle> node, const rosidl_message_type_support_t* type,
                             const std::string& topic, const QoS& qos)
    : node_(std::move(node)), publisher_(rcl_get_zero_initialized_publisher()) {
  rcl_publisher_options_t options = rcl_publisher_get_default_options();
  options.qos = qos.get_rmw_qos_profile();
  detail::check(rcl_publisher_init(&publisher_, &node_->node, type, topic.c_str(), &options),
                ("create_publisher(\"" + topic + "\")").c_str());
}

PublisherBase::~PublisherBase() {
  release(rcl_publisher_fini(&publisher_, &node_->node));
}

const char* PublisherBase::get_topic_name() const { return rcl_publisher_get_topic_name(&publisher_); }

size_t PublisherBase::get_subscription_count() const {
  size_t count = 0;
  if (rcl_publisher_get_subscription_count(&publisher_, &count) != RCL_RET_OK) rcl_reset_error();
  return count;
}

bool PublisherBase::wait_for_all_acked(std::chrono::milliseconds timeout) const {
  int64_t ns = timeout.count() < 0 ? -1 : std::chrono::duration_cast<std::chrono::nanoseconds>(timeout).count();
  rcl_ret_t ret = rcl_publisher_wait_for_all_acked(&publisher_, ns);
  if (ret != RCL_RET_OK) rcl_reset_error();
  return ret == RCL_RET_OK;
}

void PublisherBase::publish_message(const void* message) {
  detail::check(rcl_publish(&publisher_, message, nullptr), "publish");
}

SubscriptionBase::SubscriptionBase(std::shared_ptr<detail::NodeHandle> node,
                                   const rosidl_message_type_support_t* type, const std::string& topic,
                                   const QoS& qos)
    : node_(std::move(node)), subscription_(rcl_get_zero_initialized_subscription()) {
  rcl_subscription_options_t options = rcl_subscription_get_default_options();
  options.qos = qos.get_rmw_qos_profile();
  detail::check(rcl_subscription_init(&subscription_, &node_->node, type, topic.c_str(), &options),
                ("create_subscription(\"" + topic + "\")").c_str());
}

SubscriptionBase::~SubscriptionBase() {
  release(rcl_subscription_fini(&subscription_, &node_->node));
}

const char* SubscriptionBase::get_topic_name() const { return rcl_subscription_get_topic_name(&subscription_); }

size_t SubscriptionBase::get_publisher_count() const {
  size_t count = 0;
  if (rcl_subscription_get_publisher_count(&subscription_, &count) != RCL_RET_OK) rcl_reset_error();
  return count;
}

bool SubscriptionBase::take(void* message) {
  rmw_message_info_t info = rmw_get_zero_initialized_message_info();
  rcl_ret_t ret = rcl_take(&subscription_, message, &info, nullptr);
  if (ret == RCL_RET_SUBSCRIPTION_TAKE_FAILED) return false;
  detail::check(ret, "rcl_take");
  return true;
}

TimerBase::TimerBase(std::chrono::nanoseconds period, std::function<void(TimerBase&)> callback)
    : period_(period), callback_(std::move(callback)), next_call_(std::chrono::steady_clock::now() + period) {
  if (period_ <= std::chrono::nanoseconds(0)) throw std::invalid_argument("create_wall_timer: the period must be positive");
}

void TimerBase::reset() {
  std::lock_guard<std::mutex> lock(mutex_);
  next_call_ = std::chrono::steady_clock::now() + period_;
  canceled_ = false;
}

std::chrono::nanoseconds TimerBase::time_until_trigger() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return next_call_ - std::chrono::steady_clock::now();
}

bool TimerBase::call_if_due() {
  if (canceled_) return false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    auto now = std::chrono::steady_clock::now();
    if (now < next_call_) return false;
    next_call_ += period_;
    if (next_call_ <= now) next_call_ = now + period_;  // fell behind: no burst of catch-up calls
  }
  callback_(*this);
  return true;
}

double Parameter::as_double() const {
  try {
    return std::stod(value_);
  } catch (const std::exception&) {
    throw std::invalid_argument("parameter '" + name_ + "' is not a number: '" + value_ + "'");
  }
}

int64_t Parameter::as_int() const {
  try {
    return std::stoll(value_);
  } catch (const std::exception&) {
    throw std::invalid_argument("parameter '" + name_ + "' is not an integer: '" + value_ + "'");
  }
}

bool Parameter::as_bool() const {
  if (value_ == "true" || value_ == "True" || value_ == "1") return true;
  if (value_ == "false" || value_ == "False" || value_ == "0") return false;
  throw std::invalid_argument("parameter '" + name_ + "' is not true or false: '" + value_ + "'");
}

// ---------------------------------------------------------------- node
Node::Node(const std::string& node_name, const NodeOptions& options) : Node(node_name, "", options) {}

Node::Node(const std::string& node_name, const std::string& namespace_, const NodeOptions& options)
    : context_(options.context() ? options.context() : contexts::get_global_default_context()),
      logger_(node_name),
      clock_(std::make_shared<Clock>()) {
  if (!context_->is_valid()) {
    throw std::runtime_error("rclcpp::Node(\"" + node_name + "\"): call rclcpp::init(argc, argv) first");
  }
  handle_ = std::make_shared<detail::NodeHandle>();
  handle_->node = rcl_get_zero_initialized_node();
  handle_->context = context_;
  rcl_node_options_t node_options = rcl_node_get_default_options();
  node_options.enable_rosout = false;  // log lines go to the console (the runtime shows it)
  rcl_ret_t ret = rcl_node_init(&handle_->node, node_name.c_str(), namespace_.c_str(),
                                context_->get_rcl_context(), &node_options);
  if (ret != RCL_RET_OK) {
    std::string message = "rclcpp::Node(\"" + node_name + "\") failed: " + rcl_get_error_string().str;
    rcl_reset_error();
    handle_->node = rcl_get_zero_initialized_node();
    throw std::runtime_error(message);
  }
  logger_ = Logger(rcl_node_get_logger_name(&handle_->node));
}

Node::~Node() = default;

const char* Node::get_name() const { return rcl_node_get_name(&handle_->node); }
const char* Node::get_namespace() const { return rcl_node_get_namespace(&handle_->node); }
std::string Node::get_fully_qualified_name() const { return rcl_node_get_fully_qualified_name(&handle_->node); }

size_t Node::count_publishers(const std::string& topic_name) const {
  size_t count = 0;
  if (rcl_count_publishers(&handle_->node, topic_name.c_str(), &count) != RCL_RET_OK) rcl_reset_error();
  return count;
}

size_t Node::count_subscribers(const std::string& topic_name) const {
  size_t count = 0;
  if (rcl_count_subscribers(&handle_->node, topic_name.c_str(), &count) != RCL_RET_OK) rcl_reset_error();
  return count;
}

Parameter Node::get_parameter(const std::string& name) const {
  auto found = parameters_.find(name);
  if (found == parameters_.end()) {
    throw std::runtime_error("parameter '" + name + "' is not declared: call declare_parameter first");
  }
  return found->second;
}

void Node::add_subscription(const SubscriptionBase::SharedPtr& subscription) {
  std::lock_guard<std::mutex> lock(entities_mutex_);
  subscriptions_.push_back(subscription);
}

void Node::add_timer(const TimerBase::SharedPtr& timer) {
  std::lock_guard<std::mutex> lock(entities_mutex_);
  timers_.push_back(timer);
}

void Node::collect(std::vector<SubscriptionBase::SharedPtr>* subscriptions, std::vector<TimerBase::SharedPtr>* timers) {
  std::lock_guard<std::mutex> lock(entities_mutex_);
  auto gone_sub = [](const std::weak_ptr<SubscriptionBase>& w) { return w.expired(); };
  subscriptions_.erase(std::remove_if(subscriptions_.begin(), subscriptions_.end(), gone_sub), subscriptions_.end());
  auto gone_timer = [](const std::weak_ptr<TimerBase>& w) { return w.expired(); };
  timers_.erase(std::remove_if(timers_.begin(), timers_.end(), gone_timer), timers_.end());
  for (auto& weak : subscriptions_) {
    if (auto s = weak.lock()) subscriptions->push_back(std::move(s));
  }
  for (auto& weak : timers_) {
    if (auto t = weak.lock()) timers->push_back(std::move(t));
  }
}

// ---------------------------------------------------------------- executor
namespace executors {
SingleThreadedExecutor::SingleThreadedExecutor() : wait_set_(rcl_get_zero_initialized_wait_set()) {}

SingleThreadedExecutor::~SingleThreadedExecutor() {
  if (wait_set_ready_) {
    release(rcl_wait_set_fini(&wait_set_));
  }
}

void SingleThreadedExecutor::add_node(Node::SharedPtr node) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!context_) context_ = node->context_;
  nodes_.push_back(node);
}

void SingleThreadedExecutor::remove_node(Node::SharedPtr node) {
  std::lock_guard<std::mutex> lock(mutex_);
  nodes_.erase(std::remove_if(nodes_.begin(), nodes_.end(),
                              [&](const Node::WeakPtr& w) { return w.expired() || w.lock() == node; }),
               nodes_.end());
}

bool SingleThreadedExecutor::context_ok() const { return context_ && context_->is_valid(); }

void SingleThreadedExecutor::spin() {
  while (!canceled_ && context_ok()) wait_and_dispatch(kSignalPoll);
  canceled_ = false;  // a cancel() ends this spin (even one made before it started), not the next
}

void SingleThreadedExecutor::spin_some() {
  if (context_ok()) wait_and_dispatch(std::chrono::nanoseconds(0));
}

void SingleThreadedExecutor::spin_once(std::chrono::nanoseconds timeout) {
  // Until one thing was handled or the timeout passed (negative: no timeout), in slices that
  // notice a signal.
  auto end = std::chrono::steady_clock::now() + timeout;
  while (context_ok()) {
    std::chrono::nanoseconds slice = kSignalPoll;
    if (timeout.count() >= 0) {
      auto left = end - std::chrono::steady_clock::now();
      slice = std::max(std::chrono::nanoseconds(0), std::min<std::chrono::nanoseconds>(left, kSignalPoll));
    }
    if (wait_and_dispatch(slice) || (timeout.count() >= 0 && std::chrono::steady_clock::now() >= end)) return;
  }
}

bool SingleThreadedExecutor::wait_and_dispatch(std::chrono::nanoseconds timeout) {
  std::vector<SubscriptionBase::SharedPtr> subscriptions;
  std::vector<TimerBase::SharedPtr> timers;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (auto& weak : nodes_) {
      if (auto node = weak.lock()) node->collect(&subscriptions, &timers);
    }
  }
  // Timers are ours (steady clock): the wait ends no later than the next one is due.
  bool handled = false;
  for (auto& timer : timers) {
    if (!timer->is_canceled()) handled = timer->call_if_due() || handled;
  }
  for (auto& timer : timers) {
    if (!timer->is_canceled()) timeout = std::min(timeout, std::max(timer->time_until_trigger(), std::chrono::nanoseconds(0)));
  }
  if (handled) timeout = std::chrono::nanoseconds(0);  // take what is ready, then return
  if (subscriptions.empty()) {
    if (timeout.count() > 0) std::this_thread::sleep_for(timeout);
    return handled;
  }
  if (!wait_set_ready_) {
    detail::check(rcl_wait_set_init(&wait_set_, subscriptions.size(), 0, 0, 0, 0, 0, context_->get_rcl_context(),
                                    rcl_get_default_allocator()),
                  "rcl_wait_set_init");
    wait_set_ready_ = true;
  } else if (wait_set_.size_of_subscriptions != subscriptions.size()) {
    detail::check(rcl_wait_set_resize(&wait_set_, subscriptions.size(), 0, 0, 0, 0, 0), "rcl_wait_set_resize");
  } else {
    detail::check(rcl_wait_set_clear(&wait_set_), "rcl_wait_set_clear");
  }
  for (auto& subscription : subscriptions) {
    detail::check(rcl_wait_set_add_subscription(&wait_set_, subscription->get_subscription_handle(), nullptr),
                  "rcl_wait_set_add_subscription");
  }
  rcl_ret_t ret = rcl_wait(&wait_set_, timeout.count());
  if (ret == RCL_RET_TIMEOUT) {
    rcl_reset_error();
    return handled;
  }
  if (!context_ok()) return handled;  // shut down while waiting
  detail::check(ret, "rcl_wait");
  for (size_t i = 0; i < subscriptions.size(); ++i) {
    if (wait_set_.subscriptions[i] != nullptr) {
      subscriptions[i]->take_and_dispatch();
      handled = true;
    }
  }
  return handled;
}
}  // namespace executors

void spin(Node::SharedPtr node) {
  executors::SingleThreadedExecutor executor;
  executor.add_node(std::move(node));
  executor.spin();
}

void spin_some(Node::SharedPtr node) {
  executors::SingleThreadedExecutor executor;
  executor.add_node(std::move(node));
  executor.spin_some();
}

}  // namespace rclcpp
